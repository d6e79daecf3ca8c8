"""evl_bench.env"""
