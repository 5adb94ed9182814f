"""stable-baselines3 callbacks of ``radar-ego train`` (imported only when SB3 is installed)."""

from __future__ import annotations

import signal
import sys
import threading
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["ProgressCallback", "StopOnInterrupt"]


class StopOnInterrupt(BaseCallback):
    """Ctrl-C stops training after the current step, the way SB3 callbacks stop it.

    Used as a context manager around ``model.learn``: the first SIGINT only sets
    ``requested`` and ``_on_step`` then returns False, so SB3 ends ``learn`` cleanly (no
    exception inside a torch save or an optimiser step); a second SIGINT raises
    ``KeyboardInterrupt`` at once. Nothing is installed off the main thread or when SIGINT
    is ignored (a background job), and the previous handler is restored on exit.
    """

    def __init__(self) -> None:
        super().__init__(verbose=0)
        self.requested = False
        self.saving = False  # set by the caller once learn has ended: Ctrl-C is then ignored
        self._previous: Any = None

    def __enter__(self) -> StopOnInterrupt:
        if threading.current_thread() is threading.main_thread():
            current = signal.getsignal(signal.SIGINT)
            if current not in (signal.SIG_IGN, None):
                self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

    def _handle(self, signum: int, frame: Any) -> None:
        if self.saving:
            return
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(
            "Ctrl-C: stopping training after this step to save the model "
            "(Ctrl-C again to stop at once)",
            file=sys.stderr,
            flush=True,
        )

    def _on_step(self) -> bool:
        return not self.requested


class ProgressCallback(BaseCallback):
    """A tqdm bar over environment steps: steps done, steps/s, mean episode reward.

    Unlike SB3's ``progress_bar=True`` it needs no ``rich``, knows the steps SB3 will
    really train (``total``, whole rollouts) and can be closed after an interrupt.
    """

    def __init__(self, total: int | None, enabled: bool = True, desc: str = "training") -> None:
        super().__init__(verbose=0)
        self.total = total
        self.enabled = enabled
        self.desc = desc
        self.bar: Any = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(
            total=self.total,
            desc=self.desc,
            unit="step",
            disable=not self.enabled,
            dynamic_ncols=True,
        )

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.update(self.num_timesteps - self.bar.n)
        return True

    def _on_rollout_end(self) -> None:
        buffer = getattr(self.model, "ep_info_buffer", None)
        if self.bar is not None and buffer:
            self.bar.set_postfix(ep_rew_mean=f"{np.mean([e['r'] for e in buffer]):.2f}")

    def _on_training_end(self) -> None:
        self.close()

    def close(self) -> None:
        """Close the bar (idempotent; also after Ctrl-C, when SB3 skips training end)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
