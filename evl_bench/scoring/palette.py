"""One colour and line style per agent, the same in every figure (curves, the HTML report's pages).

The colour is a function of the agent's name alone, never of which other agents a figure shows or
of the order of its rows. The known agents get fixed colours from Okabe and Ito's colour-blind-safe
palette (Wong, Nature Methods 8:441, 2011), the trained RL policies shades of its reddish purple;
a ``-random-perception`` variant takes its base agent's colour with a dashed line. Any other name
gets one of Paul Tol's colour-blind-safe "muted" colours, picked by a hash of the name (two unknown
agents can therefore share a colour; their line labels still tell them apart).
"""

from __future__ import annotations

import hashlib

#: Fixed colours of the known agents (hex RGB).
KNOWN_COLOURS: dict[str, str] = {
    "frontier": "#0072B2",  # blue
    "bounce": "#E69F00",  # orange
    "rotate": "#009E73",  # bluish green
    "space-filler": "#D55E00",  # vermillion
    "random": "#666666",  # neutral grey: the chance baseline
    "rl-full-12k-sampled": "#E0A0C6",  # reddish purple, light to dark with training
    "rl-full-29k-sampled": "#B8629A",
    "rl-full-51k-sampled": "#7F3563",
}
#: Shades of the RL hue for other ``rl-*`` agents (picked by a hash of the name).
RL_SHADES = ("#B85C93", "#A34D7F", "#D98CB8", "#75345B")
#: Paul Tol's "muted" scheme without its pale sand and grey: for agents not listed above.
OTHER_COLOURS = ("#332288", "#88CCEE", "#44AA99", "#117733", "#999933", "#CC6677", "#882255", "#AA4499")
#: Name suffixes of variants drawn in their base agent's colour with a dashed line.
VARIANT_SUFFIXES = ("-random-perception",)


def base_name(name: str) -> str:
    """The agent a variant belongs to: ``bounce-random-perception`` -> ``bounce``; others unchanged."""
    for suffix in VARIANT_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


def _pick(name: str, choices: tuple[str, ...]) -> str:
    """One of ``choices``, chosen by the SHA-256 of ``name`` (stable across runs and machines)."""
    digest = hashlib.sha256(name.encode()).digest()
    return choices[int.from_bytes(digest[:8], "big") % len(choices)]


def agent_colour(name: str) -> str:
    """The agent's colour as ``"#RRGGBB"``: fixed for the known agents and their variants, otherwise
    derived from the name alone."""
    base = base_name(name)
    if base in KNOWN_COLOURS:
        return KNOWN_COLOURS[base]
    if base.startswith("rl-"):
        return _pick(base, RL_SHADES)
    return _pick(base, OTHER_COLOURS)


def agent_linestyle(name: str) -> str:
    """``"--"`` for a variant (:data:`VARIANT_SUFFIXES`), ``"-"`` otherwise (a matplotlib line style)."""
    return "--" if base_name(name) != name else "-"
