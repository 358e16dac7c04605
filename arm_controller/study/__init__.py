"""``arm-study``: the robustness study of the paper's claims, one module per step.

- :mod:`~arm_controller.study.plan`: the settings, the scenario constants, every run of the
  study (:func:`~arm_controller.study.plan.plan`) and the up-front budget check;
- :mod:`~arm_controller.study.execute`: the runs, in spawned worker processes, and the
  graph spot check;
- :mod:`~arm_controller.study.results`: one run's outcome, the graph check's, the results
  indexed (``Runs``) and ``results.json``'s runs;
- :mod:`~arm_controller.study.report`: the text of ``results.md``;
- :mod:`~arm_controller.study.figures`: the figures;
- :mod:`~arm_controller.cli.study`: the command line (``arm-study``, ``main``).

``report`` and ``figures`` depend only on ``plan`` and ``results``. This package imports
none of its modules, so that ``python -m arm_controller.cli.study`` runs the command line
once and worker processes import only what they run.
"""
