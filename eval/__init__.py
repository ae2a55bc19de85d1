"""The smc-gym leaderboard: every scripted baseline, shipped learned policy and user checkpoint
on every env's paper and held-out suites, scored by fixed protocols (:mod:`eval.protocol`).

``smc-eval leaderboard`` (or ``python -m eval leaderboard``) is the thin CLI over
:func:`eval.leaderboard.run_leaderboard`.
"""
