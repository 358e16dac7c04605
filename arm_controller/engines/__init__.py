"""Engines that run a control law against the plant, and their plumbing.

- :mod:`.inprocess`: plant, reference and law stepped in one loop (no ROS);
- :mod:`.batch`: many runs in one compiled loop on all cores (:mod:`.loop`, numba);
- :mod:`.graph`: plant, controller and recorder as ROS 2 processes on a leased domain;
- :mod:`.experiment`: the validated run list (``RunSpec``) and the engine that runs each;
- :mod:`.replay`: a law fed with a bag's joint states;
- :mod:`.processes`, :mod:`.isolation`, :mod:`.budget`: children that die with their tool,
  private ROS domains, memory and disk bounds checked before a run.

The package imports none of its modules: a node that needs :mod:`.processes` alone
imports no engine. One error type for a run: :class:`~.inprocess.RunFailed`.
"""
