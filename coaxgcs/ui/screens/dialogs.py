"""Modal dialogs: confirmation, a validated text prompt, and the help screen."""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Button, Input, Label, Static


class ConfirmScreen(ModalScreen[bool]):
    """Ask yes or no; ``y`` confirms, ``n`` or Escape refuses."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("y", "answer(True)", "Yes"),
        Binding("n,escape", "answer(False)", "No"),
    ]

    def __init__(self, question: str, detail: str = "") -> None:
        super().__init__()
        self.question = question
        self.detail = detail

    def compose(self) -> ComposeResult:
        """The question, the detail, two buttons."""
        with Vertical(id="dialog"):
            yield Label(self.question, id="question")
            if self.detail:
                yield Static(self.detail, id="detail")
            with Horizontal(id="buttons"):
                yield Button("Yes (y)", variant="error", id="yes")
                yield Button("No (n)", variant="primary", id="no")

    def on_mount(self) -> None:
        """Focus No: Enter alone never confirms."""
        self.query_one("#no", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        """Yes or No."""
        self.dismiss(event.button.id == "yes")

    def action_answer(self, yes: bool) -> None:
        """The key's answer."""
        self.dismiss(yes)


class PromptScreen(ModalScreen[str | None]):
    """Ask for a value; ``check`` returns why it is refused (None: accepted). Escape cancels."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "cancel", "Cancel")]

    def __init__(
        self, question: str, value: str = "", check: Callable[[str], str | None] | None = None
    ) -> None:
        super().__init__()
        self.question = question
        self.value = value
        self.check = check

    def compose(self) -> ComposeResult:
        """The question, the input, the error line."""
        with Vertical(id="dialog"):
            yield Label(self.question, id="question")
            yield Input(self.value, id="answer")
            yield Static("", id="error")

    def on_mount(self) -> None:
        """Focus the input."""
        self.query_one(Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """Check and return the value, or say why not and stay."""
        why = self.check(event.value) if self.check is not None else None
        if why:
            self.query_one("#error", Static).update(f"[b red]refused:[/] {why}")
            return
        self.dismiss(event.value)

    def action_cancel(self) -> None:
        """No value."""
        self.dismiss(None)


#: The help (lines of at most 70 visible characters: the dialog's width at 80 columns).
HELP = """\
[b]Ctrl+X  ABORT[/b] on every screen, in every state: stops the card and
off-board commands, vehicle to its safe state (level HOLD; disarm on
the SITL or per card).

[b]1[/b] flight [b]2[/b] card [b]3[/b] parameters [b]4[/b] log [b]5  flights[/b]  \
[b]?[/b] help  [b]Q[/b] quit
[b]A[/b]/[b]D[/b] arm/disarm (asks)  [b]H[/b] hold  [b]Ctrl+P[/b] palette  [b]Ctrl+T[/b] light/dark
Card: [b]Enter[/b] choose, [b]S[/b] start (asks; a failed preflight blocks it
  and says why), [b]F [/b] Figure 9 (after a card) / the list and table
Params: [b]/[/b] search  [b]E[/b] edit (range-checked)  [b]U[/b] upload, read back
  [b]R[/b] refresh  [b]G[/b] gains  [b]W[/b] save  [b]L[/b] load  [b]F[/b] diff (.parm files)
Flights (the logs in --log-dir): [b]Enter[/b] open (Figure 9, steps),
  [b]M[/b] mark A, [b]C[/b] compare A with the highlighted one, [b]Esc[/b] back

[b]Legend[/b] (step table): [b]#[/b] step, [b]*[/b] a note below says why a number
is missing; [b]t0[/b] start (card s); [b]size°[/b] reference change; [b]rise[/b]
10-90 % rise time; [b]OS%[/b] overshoot; [b]ts5[/b] (settle5) settling time
to within 5 %; [b]ess°[/b] steady-state error; [b]rms°[/b] RMS tracking
error; [b]-  [/b] no number (not computable, or not known yet).
Off-board: [b]guarded[/b] cycles whose command the last check refused
(not finite or out of range: nothing sent); [b]stale[/b] cycles with no
command, the sample too old on the vehicle's clock; [b]fallbacks[/b]
failed MPC solves (the controller's fallback used); [b]d_hat[/b] the
ESO's disturbance estimate; [b]x_s[/b] the artificial steady state.
Plots: (a) angle and reference, (b) rate and expected rate, (c) PWM
and expected PWM; ┆ step start, ┃ abort, │ card time now.

Letter keys work in either case. [b]Esc[/b] leaves the search box and
closes dialogs. Errors become notifications and go to the log file;
times are UTC; plots use the vehicle's clock (card screen: card time,
from arming). Up/Down/PageDown scroll this help.
"""


class HelpScreen(ModalScreen[None]):
    """The key bindings and what the abort does."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape,q,question_mark,f1", "close", "Close")]

    def compose(self) -> ComposeResult:
        """The help text (it scrolls: at 80x24 it is taller than the screen)."""
        with VerticalScroll(id="dialog"):
            yield Static(HELP, id="help-text")
            yield Button("Close (Esc)", id="close")

    def on_button_pressed(self, _event: Button.Pressed) -> None:
        """Close."""
        self.dismiss(None)

    def action_close(self) -> None:
        """Close."""
        self.dismiss(None)
