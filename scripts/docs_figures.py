"""Regenerate the docs' study figures (docs/*.png) with the exact commands the docs give.

    .venv/bin/python scripts/docs_figures.py [--out docs] [--work DIR] [--only NAME ...]
    .venv/bin/python scripts/docs_figures.py --list        # the commands, and what they make

Each figure is made by one ``formation-playground`` command (:data:`FIGURES`), run into a
work folder (a temporary one unless ``--work`` names one: the sweeps and Monte Carlo runs
resume from it when run again); the PNGs it writes are then copied into ``--out`` under the
names the docs use. The docs page (docs/study.md) shows the same commands with ``runs`` as the
work folder; a test checks that they agree. Times on a shared 2-core machine: ``paper``,
``baseline`` and ``sweep`` seconds, ``links`` about a minute, each Monte Carlo run of 2000
flights one to two minutes.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Figure:
    """A command (its arguments after ``formation-playground``; ``{work}`` is the work
    folder) and the pictures it makes: docs name -> the file it writes in its ``--out``."""

    arguments: tuple[str, ...]
    pictures: dict[str, str]

    def argv(self, work: str) -> list[str]:
        return [a.format(work=work) for a in self.arguments]

    def out(self, work: str) -> Path:
        argv = self.argv(work)
        return Path(argv[argv.index("--out") + 1])

    def shell(self, work: str = "runs") -> str:
        """The command as the docs print it."""
        return " ".join(["formation-playground", *self.argv(work)])


# fmt: off
FIGURES: dict[str, Figure] = {
    "paper": Figure(
        ("figure", "paper", "--out", "{work}/paper"),
        {name: name for name in ("fig1-nonsocial.png", "fig2-social.png", "paper-errors.png")},
    ),
    "baseline": Figure(
        ("figure", "baseline", "--out", "{work}/baseline", "--duration", "12"),
        {"baseline-linear.png": "baseline-linear.png"},
    ),
    "links": Figure(("figure", "links", "--out", "{work}/links"), {"links.png": "links.png"}),
    "sweep": Figure(
        ("sweep", "--preset", "paper-social", "--alpha-beta", "0.111,0.2,0.333,0.6,1,2,3,5,9",
         "--topology", "chain,ring,star,complete", "--duration", "60", "--output-dt", "0.05",
         "--out", "{work}/sweep-topology"),
        {"sweep-tradeoff.png": "tradeoff.png", "sweep-formation-time.png": "formation_time.png"},
    ),
    "montecarlo-social": Figure(
        ("montecarlo", "--preset", "paper-social", "-n", "1000", "--seed", "1",
         "--baseline", "linear", "--duration", "800", "--output-dt", "0.25",
         "--out", "{work}/mc-social"),
        {"montecarlo-social.png": "histograms.png"},
    ),
    "montecarlo-nonsocial": Figure(
        ("montecarlo", "--preset", "paper-nonsocial", "-n", "1000", "--seed", "1",
         "--baseline", "linear", "--duration", "300", "--output-dt", "0.25",
         "--out", "{work}/mc-nonsocial"),
        {"montecarlo-nonsocial.png": "histograms.png"},
    ),
    "montecarlo-mild": Figure(
        ("montecarlo", "--preset", "paper-social", "-n", "1000", "--seed", "2",
         "--attitude", "reference", "--angular-velocity-radius", "0", "--position-radius", "3",
         "--velocity-radius", "1", "--baseline", "linear", "--duration", "400",
         "--output-dt", "0.25", "--out", "{work}/mc-mild"),
        {"montecarlo-mild.png": "histograms.png"},
    ),
}
# fmt: on


def pictures() -> list[str]:
    """Every picture this script makes."""
    return [name for figure in FIGURES.values() for name in figure.pictures]


def make(name: str, work: Path, out: Path) -> list[Path]:
    """Run figure ``name``'s command into ``work`` and copy its pictures into ``out``."""
    figure = FIGURES[name]
    argv = figure.argv(str(work))
    figure.out(str(work)).mkdir(parents=True, exist_ok=True)
    print(f"$ {figure.shell(str(work))}", flush=True)
    subprocess.run([sys.executable, "-m", "formation_playground", *argv], check=True)
    written = []
    for docs_name, made in figure.pictures.items():
        target = out / docs_name
        shutil.copyfile(figure.out(str(work)) / made, target)
        written.append(target)
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs"), help="where the pictures go")
    parser.add_argument("--work", help="the commands' folder (default: a temporary one)")
    parser.add_argument("--only", nargs="+", choices=list(FIGURES), help="these figures only")
    parser.add_argument("--list", action="store_true", help="print the commands and stop")
    args = parser.parse_args()
    names = args.only or list(FIGURES)
    if args.list:
        for name in names:
            figure = FIGURES[name]
            print(f"{name}: {figure.shell()}  ->  {', '.join(figure.pictures)}")
        return
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="docs-figures-") as scratch:
        work = Path(args.work) if args.work else Path(scratch)
        for name in names:
            for path in make(name, work, out):
                print(path, flush=True)


if __name__ == "__main__":
    main()
