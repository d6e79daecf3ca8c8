"""The paper's pre-specified baselines (Nilsson et al., AAAI 2021, section 3.1), each an evl-bench agent plugin."""
