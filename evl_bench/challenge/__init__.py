"""Challenge rounds: hidden test episodes derived from a host's secret, tagged records, submissions."""
