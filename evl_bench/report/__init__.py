"""The static HTML report of a results folder (``evl-bench report``): the leaderboard, a page per task
split, agent, episode and house, pictures in a content-keyed cache (docs/report.md)."""
