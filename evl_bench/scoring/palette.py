"""One colour, line style and marker per agent, the same in every figure (curves, the HTML report's
pages), and the short name figures and tables show.

The colour is a function of the agent's name alone, never of which other agents a figure shows or
of the order of its rows. The known agents get fixed colours from Okabe and Ito's colour-blind-safe
palette (Wong, Nature Methods 8:441, 2011); a ``-random-perception`` variant takes its base agent's
colour with a dashed line. The trained RL policies are one family in the hue of its reddish purple:
an ``rl-*`` name that ends in its training steps (``...-37k-sampled``) gets a lightness from them
(light early in training, dark late) and a marker from the rest of its name (its training recipe),
so that the exports of one run share a marker and darken along it. Any other name gets one of Paul
Tol's colour-blind-safe "muted" colours, picked by a hash of the name (two unknown agents can
therefore share a colour; their line labels still tell them apart).
"""

from __future__ import annotations

import hashlib
import re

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
#: The RL family's lightness ramp: the colour at 0 training steps and at :data:`RL_STEPS_DARK` or more.
RL_LIGHT, RL_DARK = "#E8A0CC", "#5C1F47"
RL_STEPS_DARK = 60_000
#: Markers of the RL recipes (matplotlib codes), picked by a hash of the name without its steps.
RL_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">")
#: An ``rl-*`` name's training steps: its last ``<n>k`` part (``rl-full-explore33k-11k-sampled``: 11k).
_STEPS = re.compile(r"-(\d+)k(?=-|$)")
#: Longest name shown whole (:func:`short_name`).
SHORT_NAME_CHARS = 30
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


def _rl_steps(name: str) -> tuple[int, str] | None:
    """An ``rl-*`` name's training steps and its recipe (the name without them), or None."""
    found = list(_STEPS.finditer(name)) if name.startswith("rl-") else []
    if not found:
        return None
    m = found[-1]
    return int(m.group(1)) * 1000, name[: m.start()] + name[m.end() :]


def _mix(a: str, b: str, t: float) -> str:
    """The colour a fraction ``t`` of the way from ``a`` to ``b`` (hex RGB, linear in sRGB)."""
    pa, pb = (tuple(int(c[i : i + 2], 16) for i in (1, 3, 5)) for c in (a, b))
    return "#" + "".join(f"{round(x + (y - x) * t):02X}" for x, y in zip(pa, pb, strict=True))


def agent_colour(name: str) -> str:
    """The agent's colour as ``"#RRGGBB"``: fixed for the known agents and their variants, for other
    RL exports a shade of the RL hue by training steps, otherwise derived from the name alone."""
    base = base_name(name)
    if base in KNOWN_COLOURS:
        return KNOWN_COLOURS[base]
    if base.startswith("rl-"):
        steps = _rl_steps(base)
        if steps is None:
            return _pick(base, RL_SHADES)
        return _mix(RL_LIGHT, RL_DARK, min(steps[0], RL_STEPS_DARK) / RL_STEPS_DARK)
    return _pick(base, OTHER_COLOURS)


def agent_marker(name: str) -> str | None:
    """A marker for the lines of RL exports other than the known ones (one per training recipe, a
    matplotlib marker code); None (no marker) for every other agent."""
    base = base_name(name)
    steps = _rl_steps(base) if base not in KNOWN_COLOURS else None
    return _pick(steps[1], RL_MARKERS) if steps is not None else None


def short_name(name: str, chars: int = SHORT_NAME_CHARS) -> str:
    """The agent's name where it has to fit (figure labels, the report's tables): whole up to ``chars``
    characters, else its start and its end around an ellipsis (``rl-full-explore…-3-51k-sampled``), which
    keeps the parts that tell exports apart. A function of the name alone."""
    if len(name) <= chars:
        return name
    tail = (chars - 1) // 2
    return name[: chars - 1 - tail] + "…" + name[-tail:]


def agent_linestyle(name: str) -> str:
    """``"--"`` for a variant (:data:`VARIANT_SUFFIXES`), ``"-"`` otherwise (a matplotlib line style)."""
    return "--" if base_name(name) != name else "-"
