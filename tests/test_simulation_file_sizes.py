"""The simulation stack stays in modules of one concern each (simulation/solvers/: one per
integrator family; docs/architecture.md): no module in simulation/ over LIMIT lines."""
from pathlib import Path

import ccdyn_gen.simulation as simulation

LIMIT = 400
ROOT = Path(simulation.__file__).parent


def test_no_simulation_module_is_over_the_limit():
    counts = {str(path.relative_to(ROOT)): len(path.read_text().splitlines())
              for path in sorted(ROOT.rglob("*.py"))}
    assert "solvers/compiled.py" in counts and "plan.py" in counts
    over = {name: lines for name, lines in counts.items() if lines > LIMIT}
    assert over == {}, f"modules in simulation/ over {LIMIT} lines (split them): {over}"
