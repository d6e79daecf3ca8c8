"""evl_bench.runner"""
