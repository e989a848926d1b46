"""The splash: drawn first, within a second of start, saying what is starting and how far it is.

It imports nothing but Textual and Rich: the engine's modules (numpy, the link, the
controller) load meanwhile, in the engine's process and in a worker thread of this one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.screen import Screen
from textual.widgets import Static

if TYPE_CHECKING:
    from coaxgcs.console.state import Snapshot


def splash_text(steps: Sequence[str], step: int, error: str = "") -> Text:
    """The steps of the start, each done (✔), under way (…), failed (✘) or to come (·)."""
    t = Text()
    t.append("coaxgcs flight-test console\n\n", style="bold")
    t.append("starting:\n")
    for i, name in enumerate(steps):
        if i < step:
            t.append(f" ✔ {name}\n", style="green")
        elif i == step and error:
            t.append(f" ✘ {name}\n", style="bold red")
        elif i == step:
            t.append(f" … {name}\n", style="bold")
        else:
            t.append(f" · {name}\n", style="dim")
    if error:
        t.append(f"\n{error}\n", style="red")
        t.append("\nQ quits (details in the log folder's console.log and engine.log)")
    else:
        t.append("\nthe flight screen follows; Q quits, Ctrl+X aborts at any time", style="dim")
    return t


class SplashScreen(Screen[None]):
    """What is starting: the engine, the built-in SITL, the link (see the module docstring)."""

    DEFAULT_CSS = """
    SplashScreen { align: center middle; }
    SplashScreen #splash { width: auto; max-width: 100%; height: auto; padding: 1 2;
                           border: round $primary; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("Q,q", "app.quit_console", "Quit")]

    def __init__(self, steps: Sequence[str] = ()) -> None:
        super().__init__()
        self.steps = list(steps)
        self.step = 0
        self.error = ""
        self.text = Static(splash_text(self.steps, 0), id="splash")

    def compose(self) -> ComposeResult:
        """The steps."""
        yield self.text

    def show_steps(self) -> None:
        """Redraw with :attr:`steps` as they are now."""
        self.text.update(splash_text(self.steps, self.step, self.error))

    def show(self, s: Snapshot) -> None:
        """Redraw when the start has moved on (or failed)."""
        step, error = s.startup.step, s.startup.error
        if (step, error) != (self.step, self.error):
            self.step, self.error = step, error
            self.text.update(splash_text(self.steps, step, error))
