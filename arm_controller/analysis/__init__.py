"""Scoring and presenting runs: the paper's metrics and tables, statistics, figures.

- :mod:`.metrics`: Section 4.2's RMSE (``score``, ``score_run``) and the velocity filter;
- :mod:`.report`: Tables 2 and 3 beside the paper (:mod:`.paper`), and the tools' JSON;
- :mod:`.score`: one bag's summary; :mod:`.stats`: Student-t intervals for the study;
- :mod:`.plots`: the paper's figures (matplotlib, imported only by who draws).
"""

from __future__ import annotations

from arm_controller.analysis.metrics import Scores, score, score_run
from arm_controller.analysis.report import RunSummary, format_tables

__all__ = ["RunSummary", "Scores", "format_tables", "score", "score_run"]
