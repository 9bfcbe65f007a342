"""Regenerate every figure under docs/figures/ (``make docs``)."""

from __future__ import annotations

from docs import (
    figures_dynamics,
    figures_planning,
    figures_terramechanics,
    figures_uncertainty,
)


def main() -> None:
    for module in (
        figures_planning,
        figures_terramechanics,
        figures_dynamics,
        figures_uncertainty,
    ):
        print(f"{module.__name__} ...", flush=True)
        module.main()
    print("docs.figures_uncertainty.sensitivity ...", flush=True)
    figures_uncertainty.sensitivity()


if __name__ == "__main__":
    main()
