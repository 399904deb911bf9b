"""Experiments on top of the simulator and the controller: campaigns of closed-loop runs (serially or on Ray), the
paper's Fig. 6 study, the identification maneuvers and in-process closed-loop runners.

``closed_loop`` and ``paper`` fly the paper's scenario on the nonlinear kinematics; ``path_following`` and
``maneuvers`` fly the companion's follower and the zigzag / turning-circle tests on the simulated boat
(``sim.world``); ``campaign`` runs many of those runs. ``python -m experiments`` is the command line. Nothing in
``sim`` or ``autopilot`` imports this package (their entry points only dispatch to it for the aliases
``python -m sim campaign`` and ``python -m autopilot paper``).
"""
