"""`ioc reference --cycle all --out DIR`: rom_cycles.csv and each cycle's reference files."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ioc.mocap.reference import Reference
from ioc.outputs.reference import FLOAT_FORMAT, reference_tables, write_reference_figures
from ioc.storage.atomic import write_directory
from ioc.study.cycles import rom_table


def write_cycle_outputs(refs: Sequence[Reference], out: Path, contacts: str, figure_format: str) -> list[Path]:
    """rom_cycles.csv and, per cycle, `cycle_<k>/` with `ioc reference --out`'s files; all or nothing."""
    def fill(staging: Path) -> None:
        rom_table(refs).to_csv(staging / "rom_cycles.csv", index=False, float_format=FLOAT_FORMAT)
        for k, ref in enumerate(refs, start=1):
            folder = staging / f"cycle_{k}"
            folder.mkdir()
            tables = reference_tables(ref, contacts)
            for name, table in tables.items():
                table.to_csv(folder / name, index=False, float_format=FLOAT_FORMAT)
            write_reference_figures(ref, folder, tables, figure_format)

    return write_directory(out, fill)
