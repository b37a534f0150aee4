"""Queries: the query model and its hash-checked files, the named queries, and how screened sets are made.

* :mod:`~towerbench.queries.model`: :class:`~towerbench.queries.model.Query`, query-set files, the tuning/test
  split files and the env's episode pools;
* :mod:`~towerbench.queries.named`: the paper's Tests A and B (their specs and packaged file);
* :mod:`~towerbench.queries.screening` and :mod:`~towerbench.queries.generator`: endpoint screening, the
  planner-independent feasibility oracles, difficulty labels, ``towerbench gen-queries``;
* :mod:`~towerbench.queries.named_search`: the search behind Test B.
"""
