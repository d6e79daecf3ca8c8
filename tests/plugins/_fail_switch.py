"""Which episodes the misbehaving test plugins misbehave in: those whose seed is listed in
$EVL_TEST_FAIL_SEEDS (comma-separated), or every episode when it is not set."""

import os


def misbehaves(info) -> bool:
    seeds = os.environ.get("EVL_TEST_FAIL_SEEDS")
    return seeds is None or str(info["seed"]) in seeds.split(",")
