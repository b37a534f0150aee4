"""Reading trial records: the leaderboard's tables, pages, web site, claims, plots and statistics.

Nothing here plans: it reads ``results.jsonl`` files (:mod:`towerbench.experiment.results`).
"""
