"""Device buffers with host mirrors for MPI. On CUDA the mirror is pinned host memory (the MPI library need not
be CUDA-aware, and pinned copies run at full PCIe/NVLink-C2C speed); on the CPU the device array is host
memory already, so the mirror is the array itself and the copies vanish."""

from __future__ import annotations

import numpy as np
import warp as wp


class Buffer:
    def __init__(self, dtype, device: str):
        self.dtype = dtype
        self.device = device
        self.cuda = str(device).startswith("cuda")
        self.capacity = 0
        self.dev: wp.array | None = None
        self.host: wp.array | None = None

    def ensure(self, n: int) -> Buffer:
        if n > self.capacity or self.dev is None:
            self.capacity = max(int(n * 1.25) + 16, 64)
            self.dev = wp.empty(self.capacity, dtype=self.dtype, device=self.device)
            self.host = (wp.empty(self.capacity, dtype=self.dtype, device="cpu", pinned=True) if self.cuda
                         else self.dev)
        return self

    def view(self, n: int) -> np.ndarray:
        """The host side as numpy (no copy), first n elements."""
        return self.host.numpy()[:n]

    def to_host(self, n: int) -> None:
        """Asynchronous on CUDA: synchronize before reading the host side."""
        if self.cuda and n:
            wp.copy(self.host, self.dev, count=n)

    def to_device(self, n: int) -> None:
        if self.cuda and n:
            wp.copy(self.dev, self.host, count=n)


class Buffers:
    """Named buffers (with host mirrors) and device-only scratch arrays, created on first use and grown on
    demand; growth never shrinks, so steady-state steps allocate nothing."""

    def __init__(self, device: str):
        self.device = device
        self.cuda = str(device).startswith("cuda")
        self._b: dict[str, Buffer] = {}
        self._s: dict[str, wp.array] = {}

    def scratch(self, name: str, dtype, n: int) -> wp.array:
        a = self._s.get(name)
        if a is None or a.dtype != dtype or a.shape[0] < n:
            a = self._s[name] = wp.empty(max(int(n * 1.25) + 16, 64), dtype=dtype, device=self.device)
        return a

    def get(self, name: str, dtype, n: int) -> Buffer:
        b = self._b.get(name)
        if b is None or b.dtype != dtype:
            b = self._b[name] = Buffer(dtype, self.device)
        return b.ensure(n)

    def sync(self) -> None:
        if self.cuda:
            wp.synchronize_device(self.device)
