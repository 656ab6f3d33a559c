"""`${gala:cpu_precision}` (gala_exp.trainer.native_bf16_precision): experiment=stage1 trains at Table VI's
bf16-mixed exactly where the CPU has bf16 instructions — checked against the kernel's own CPU flags, not torch's
cpuinfo the function reads — and the zoo's publishing recipes (and stage1_sim, gala.sim's) stay fp32 on every machine."""

from __future__ import annotations

import platform
from pathlib import Path

import pytest

from gala_exp.trainer import native_bf16_precision
from gala_testing import compose_config


def _cpu_flags() -> set[str]:
    text = Path("/proc/cpuinfo").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("flags"))
    return set(line.split(":", 1)[1].split())


@pytest.mark.skipif(platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"),
                    reason="the CPU flags are read from Linux's /proc/cpuinfo on x86")
def test_bf16_exactly_where_the_cpu_has_the_instructions():
    flags = _cpu_flags()
    native = bool({"avx512_bf16", "amx_tile"} & flags)
    assert native_bf16_precision() == ("bf16-mixed" if native else "32-true")
    assert native_bf16_precision("16-mixed") == ("bf16-mixed" if native else "16-mixed")


def test_stage1_takes_it_and_the_zoo_publishes_in_fp32(tmp_path):
    assert compose_config(["experiment=stage1"], tmp_path=tmp_path).trainer.precision == native_bf16_precision()
    for experiment in ("zoo_publish", "zoo_publish_sim", "stage1_sim"):
        assert compose_config([f"experiment={experiment}"], tmp_path=tmp_path).trainer.precision == "32-true"
    # an explicit choice wins over the resolver
    cfg = compose_config(["experiment=stage1", "trainer.precision=32-true"], tmp_path=tmp_path)
    assert cfg.trainer.precision == "32-true"
