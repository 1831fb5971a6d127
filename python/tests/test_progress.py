"""Long calls (crates/radiosity/src/progress.rs, crates/radiosity-py/src/progress.rs): the GIL
is released, Ctrl-C raises KeyboardInterrupt between batches, the callback sees the phases,
an exception in the callback stops the work and propagates."""

from __future__ import annotations

import _thread
import threading

import pytest

import radiosity as rs


def slow_solve_args() -> dict[str, object]:
    # Form factors of ~2,500 elements: a few seconds of work in many rows.
    return {"elements": 2500, "quality": "preview"}


def test_gil_is_released_during_a_solve(cornell: rs.Scene) -> None:
    counts = {"during": 0}
    running = threading.Event()
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            if running.is_set():
                counts["during"] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        running.set()
        sol = rs.solve(cornell, **slow_solve_args())  # type: ignore[arg-type]
        running.clear()
    finally:
        stop.set()
        t.join()
    assert sol.converged
    # With the GIL held for the whole solve the other thread could not count at all.
    assert counts["during"] > 1000


def test_progress_callback_sees_the_phases(cornell: rs.Scene) -> None:
    seen: list[tuple[str, int, int]] = []
    rs.solve(cornell, progress=lambda p, d, t: seen.append((p, d, t)), **slow_solve_args())  # type: ignore[arg-type]
    phases = [p for p, _, _ in seen]
    assert "form factors" in phases and any(p.startswith("solve (") for p in phases)
    assert all(0 <= d <= t for _, d, t in seen)
    ff = [(d, t) for p, d, t in seen if p == "form factors"]
    assert ff[-1][0] == ff[-1][1]  # the phase ended complete


def test_ctrl_c_interrupts_and_leaves_a_usable_state(cornell: rs.Scene) -> None:
    seen: list[tuple[str, int, int]] = []
    sent: list[bool] = []

    def progress(phase: str, done: int, total: int) -> None:
        seen.append((phase, done, total))
        if phase == "form factors" and 0 < done < total and not sent:
            sent.append(True)
            _thread.interrupt_main()  # as if Ctrl-C were pressed now

    with pytest.raises(KeyboardInterrupt):
        rs.solve(cornell, progress=progress, **slow_solve_args())  # type: ignore[arg-type]
    ff = [(d, t) for p, d, t in seen if p == "form factors"]
    assert ff and ff[-1][0] < ff[-1][1]  # stopped before the matrix was complete
    assert not any(p.startswith("solve (") for p, _, _ in seen)
    # Nothing is left half-done: the next call works.
    assert rs.solve(cornell, quality="preview", elements=200).converged


def test_ctrl_c_from_another_thread_interrupts_view_factors(cornell: rs.Scene) -> None:
    mesh = cornell.mesh(elements=2500)
    started = threading.Event()

    def interrupt() -> None:
        started.wait()
        _thread.interrupt_main()

    t = threading.Thread(target=interrupt)
    t.start()
    done: list[int] = []

    def progress(phase: str, d: int, n: int) -> None:
        started.set()
        done.append(d)

    try:
        with pytest.raises(KeyboardInterrupt):
            rs.view_factors(mesh, progress=progress)
    finally:
        started.set()
        t.join()
    assert done[-1] < len(mesh)


def test_callback_exception_stops_the_work(cornell: rs.Scene) -> None:
    def progress(phase: str, done: int, total: int) -> None:
        raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        rs.solve(cornell, progress=progress, **slow_solve_args())  # type: ignore[arg-type]
