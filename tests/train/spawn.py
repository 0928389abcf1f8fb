"""Test helper: run a function in N spawned processes on loopback, bounded in time."""

import socket
import time

import pytest
import torch.multiprocessing as mp


def free_port() -> int:
    """A free TCP port on 127.0.0.1 for the gloo rendezvous."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_spawned(fn, args: tuple, nprocs: int, seconds: float, what: str) -> None:
    """``fn(rank, *args)`` in ``nprocs`` spawned processes; kill them and fail the test after ``seconds``."""
    ctx = mp.start_processes(fn, args=args, nprocs=nprocs, join=False, start_method="spawn")
    deadline = time.monotonic() + seconds
    while not ctx.join(timeout=1):
        if time.monotonic() > deadline:
            for p in ctx.processes:
                p.kill()
            pytest.fail(f"{what} did not finish in {seconds:.0f} s")
