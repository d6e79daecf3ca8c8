"""evl_bench.world"""
