"""evl_bench.scoring"""
