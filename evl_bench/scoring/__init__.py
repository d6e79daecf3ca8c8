"""evl_bench.scoring: tables, bootstrap intervals, curves, result bundles and the leaderboard.

Reads only the results files written by ``evl_bench.runner.records``.
"""
