"""evl_bench.agents"""
