"""evl_bench.perception"""
