"""Type stubs of the Rust half of the package (python/src/lib.rs)."""

from typing import Callable, List, Optional, Tuple

def resolve_config(text: str, overrides: List[str] = ...) -> str:
    """The TOML configuration `text` with `section.key=value` overrides, validated and
    resolved; raises ValueError naming the key and its allowed range."""

def run(text: str, out: str, force: bool = ..., progress: Optional[Callable[[float, float], None]] = ...) -> str:
    """Runs the resolved configuration into the run folder `out` (as `foam run --out`);
    returns summary.json. KeyboardInterrupt on Ctrl-C (after a checkpoint), RuntimeError
    with the diagnosis on a failure."""

def resume(out: str, progress: Optional[Callable[[float, float], None]] = ...) -> str:
    """Continues the interrupted run in `out`; returns summary.json."""

def cli(args: List[str]) -> None:
    """Runs a command of the `foam` binary in this process (args without the program name)."""

def _panic(message: str) -> None:
    """Panics (for the test that a panic reaches Python as an exception)."""

class Simulation:
    """A simulation in memory (lengths in <R>, energies in F0 <R>, times in tau_d)."""

    def __init__(self, text: str, start: Optional[str] = ...) -> None: ...
    def run_until(self, strain: float) -> None: ...
    def step(self, until: float) -> None: ...
    @property
    def t(self) -> float: ...
    @property
    def strain(self) -> float: ...
    @property
    def positions(self) -> List[Tuple[float, float]]: ...
    @property
    def radii(self) -> List[float]: ...
    @property
    def kinds(self) -> List[int]: ...
    @property
    def contacts(self) -> List[Tuple[int, int]]: ...
    @property
    def energy(self) -> float: ...
    @property
    def stress_xy(self) -> float: ...
    @property
    def bubble_energies(self) -> List[float]: ...
    @property
    def power(self) -> List[float]: ...
    @property
    def e_b(self) -> float: ...
    @property
    def drops(self) -> List[Tuple[float, float, float, int, bool]]: ...
    @property
    def counters(self) -> Tuple[int, int, int]: ...
