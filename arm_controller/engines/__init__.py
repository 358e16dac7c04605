"""The engines that run an experiment: in-process, graph, composed and the compiled batch engine."""
