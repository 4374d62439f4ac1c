"""The in-page lesson: social vs non-social, in six short steps (text and plain data only).

Each step has one plain paragraph for students and a *Show me* action: which preset every
fleet flies, with which gains, what is changed from the preset, and which camera to use.
:mod:`.lesson` turns a step into session requests; nothing here touches a session.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

from ..session import edits
from ..session.edits import Draft

NON_SOCIAL, SOCIAL = (3.0, 3.0), (1.0 / 3.0, 1.0 / 3.0)


@dataclass(frozen=True)
class Start:
    """UAV ``uav`` (0-based) starts at ``position`` (m, NED, at t = 0), its reference's
    velocity and attitude kept. ``position`` None: it starts on its reference."""

    uav: int
    position: tuple[float, float, float] | None


@dataclass(frozen=True)
class ShowMe:
    preset: str = "paper-social"
    gains: tuple[tuple[float, float], ...] = (NON_SOCIAL, SOCIAL)  # (α, β) per fleet
    camera: str = "broadside"
    starts: tuple[Start, ...] = ()
    sigma: str = "bounded"  # "bounded" (the preset's) or "linear" (k0 = 1)
    cut_edges: tuple[tuple[int, int], ...] = ()  # removed from both graphs (0-based)
    open_folder: str | None = None  # a panel folder worth looking at
    #: Playback speed (× real time, one of the Run folder's speeds): slow motion where the
    #: physics is faster than the eye.
    speed: float = 1.0


@dataclass(frozen=True)
class Step:
    title: str
    text: str
    show_me: ShowMe


STEPS = (
    Step(
        "1. Selfish or social?",
        "Two fleets of five UAVs fly the same mission from the same start. Only UAV 5 "
        "starts out of place. The blue fleet (top) cares three times more about its own "
        "path (its pale ghost) than about its neighbours. The red fleet (bottom) cares three "
        "times more about its neighbours. Watch UAVs 1–4: in the blue fleet they stay on "
        "their ghosts; in the red fleet they leave them to meet UAV 5, and the lines from "
        "each UAV to its ghost grow.",
        ShowMe(),
    ),
    Step(
        "2. The trade-off curve",
        "Being social has a price. The curve below the plots shows, for 30 settings from "
        "selfish to social, how far the UAVs stray from their own paths (left–right) and "
        "how long the group takes to close up and to get back on its paths (up–down). The "
        "dots are the two fleets. Show me moves the red fleet to a middle setting: watch its "
        "dot slide along the curve.",
        ShowMe(gains=(NON_SOCIAL, (1.0, 1.0)), open_folder="Trade-off curve"),
    ),
    Step(
        "3. News travels along the graph",
        "The dark lines show who talks to whom: each UAV only hears its neighbours. Now "
        "every UAV starts in place, and UAV 1 is pushed 1.5 m up. UAV 2 reacts first, "
        "then 3, then 4, then 5: the disturbance spreads link by link, strongly in the "
        "social fleet and hardly at all in the selfish one. It is over in under a second, "
        "so Show me plays it at 1/4× speed (see *Speed* under *Run*).",
        ShowMe(starts=(Start(0, (2.0, 2.0, -1.5)), Start(4, None)), speed=0.25),
    ),
    Step(
        "4. The guarantee",
        "The controller comes with a proof: if the talk graph connects everyone and each "
        "UAV's push is capped, every UAV gets back into formation from almost any "
        "start, and its thrust never drops to zero. Here UAV 5 starts 10 m below its "
        "place. Both fleets recover, and the thrust plot stays above its floor ε.",
        ShowMe(starts=(Start(4, (-2.0, -2.0, 10.0)),), open_folder="Guarantee (Proposition 15)"),
    ),
    Step(
        "5. What breaks it: a broken graph",
        "Cut the link between UAVs 2 and 3. UAVs 1 and 2 no longer hear about UAV 5 "
        "and stay put, even in the social fleet. Each UAV still flies home on its own, "
        "but the group no longer acts as one, and the guarantee panel says the proof no "
        "longer applies.",
        ShowMe(cut_edges=((1, 2),), open_folder="Guarantee (Proposition 15)"),
    ),
    Step(
        "6. What breaks it: an uncapped push",
        "Same start as step 4 (UAV 5 is 10 m low), but now the push toward the formation "
        "grows without limit (linear σ). A neighbour asks for more than gravity can give: "
        "its thrust would have to point downwards. The run stops at once and says which "
        "UAV failed and when. Show me of step 4 puts the cap back.",
        ShowMe(starts=(Start(4, (-2.0, -2.0, 10.0)),), sigma="linear"),
    ),
)


def apply_changes(draft: Draft, show_me: ShowMe) -> Draft:
    """The preset's draft with the step's starts, graph cuts and σ (gains are set per fleet
    afterwards). Pure: returns a new dict."""
    out = copy.deepcopy(draft)
    for start in show_me.starts:
        uav = out["uavs"][start.uav]
        uav["initial"] = None if start.position is None else {"position": list(start.position)}
    for i, j in show_me.cut_edges:
        out = edits.set_edge(out, "position", i, j, False)
        out = edits.set_edge(out, "velocity", i, j, False)
    if show_me.sigma == "linear":
        out = edits.set_sigma(out, "linear", 1.0, 1.0)
    elif show_me.sigma != "bounded":
        raise ValueError(f"sigma must be 'bounded' or 'linear', not {show_me.sigma!r}")
    return out
