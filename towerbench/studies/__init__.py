"""Studies that run trials through the experiment loop and write their own reports.

``towerbench perf`` (checker cost and agreement, planners side by side), ``towerbench first-solution`` and
``towerbench tune`` (measured defaults, on tuning queries only).
"""
