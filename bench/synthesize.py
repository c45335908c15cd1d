"""Synthesis speed: 31 years of daily 100 x 100 maps against writing the same arrays with numpy.

Prints seconds for (1) the GMM synthesis into RAM, (2) into `.npy` files by `NpyWriter` as the
stage does, (3) into memory-mapped files (the stage's former way), (4) `np.save` of the two
finished arrays (the baseline), and the ratios to the baseline.
Run: `python bench/synthesize.py [--days 11323] [--size 100]`.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from pasture.grid import FieldGrid
from pasture.synthesis.gmm import Basis, basis_maps, basis_weights, synthesize_into
from adapters.tables import NpyWriter, create_npy
from adapters.params import load_params


def timed(function) -> float:
    started = time.perf_counter()
    function()
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=int, default=11323)
    parser.add_argument("--size", type=int, default=100)
    args = parser.parse_args()
    config = load_params().synthesize
    grid = FieldGrid(args.size, args.size, 10.0, 10.0)
    bases = [Basis(**basis.model_dump()) for basis in config.bases]
    maps = basis_maps(grid, bases)
    days = np.arange(args.days)
    history = 90 + 70 * np.sin(2 * np.pi * days / 365.25)  # 20..160 mm, like the Iowa history
    shape = (args.days, args.size, args.size)

    def synthesize(noisy: np.ndarray, truth: np.ndarray) -> None:
        rng = np.random.default_rng(config.seed)
        weights = basis_weights(args.days, bases, 2.0, 22.0, rng)
        synthesize_into(history, weights, maps, 5.0, 3.0, rng, noisy, truth, config.chunk_days)

    noisy = np.zeros(shape, np.float32)  # touched up front: page faults are not compute
    truth = np.zeros(shape, np.float32)
    in_ram = min(timed(lambda: synthesize(noisy, truth)) for _ in range(2))
    with tempfile.TemporaryDirectory(dir=".") as folder:
        folder = Path(folder)

        def into_files(open_file, finish) -> None:
            outputs = [open_file(folder / name, shape) for name in ("heights.npy", "truth.npy")]
            synthesize(*outputs)
            for output in outputs:
                finish(output)

        memmapped = timed(lambda: into_files(create_npy, np.memmap.flush))
        on_disk = timed(lambda: into_files(NpyWriter, NpyWriter.close))
        save = timed(lambda: (np.save(folder / "a.npy", noisy), np.save(folder / "b.npy", truth)))
    gigabytes = 2 * noisy.nbytes / 1e9
    print(f"synthesis of {shape} x 2 arrays ({gigabytes:.2f} GB), float32")
    print(f"  compute into RAM          {in_ram:6.2f} s")
    print(f"  compute into .npy files   {on_disk:6.2f} s   (the stage's way)")
    print(f"  compute into memory maps  {memmapped:6.2f} s")
    print(f"  np.save of both arrays    {save:6.2f} s   (baseline)")
    print(f"  ratio compute / np.save   {in_ram / save:6.2f}")
    print(f"  ratio files   / np.save   {on_disk / save:6.2f}")
    print(f"  ratio memmap  / np.save   {memmapped / save:6.2f}")


if __name__ == "__main__":
    main()
