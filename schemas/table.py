"""Table definitions as code: one :class:`TableSchema` per on-disk table.

The Arrow schema, write-time validation and the documentation in ``data/README.md`` are all
derived from these definitions; nothing else spells out a column.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from schemas.errors import SchemaError


@dataclass(frozen=True)
class Column:
    """One column: Arrow type, nullability, unit, meaning and (for enums) the allowed values."""

    name: str
    type: pa.DataType
    description: str
    nullable: bool = False
    unit: str | None = None
    allowed: tuple[str, ...] | None = None

    def arrow_field(self) -> pa.Field:
        meta = {"description": self.description}
        if self.unit:
            meta["unit"] = self.unit
        if self.allowed:
            meta["allowed"] = ",".join(self.allowed)
        return pa.field(self.name, self.type, nullable=self.nullable, metadata=meta)


@dataclass(frozen=True)
class TableSchema:
    """A named, versioned table made of :class:`Column` s."""

    name: str
    version: int
    description: str
    columns: tuple[Column, ...]
    path: str = field(default="")  # where it lives, for the docs (layout.py holds the real paths)

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.columns]

    def column(self, name: str) -> Column:
        for c in self.columns:
            if c.name == name:
                return c
        raise KeyError(name)

    def arrow_schema(self) -> pa.Schema:
        return pa.schema(
            [c.arrow_field() for c in self.columns],
            metadata={"table": self.name, "schema_version": str(self.version)},
        )

    def empty(self) -> pa.Table:
        return self.arrow_schema().empty_table()

    def from_rows(self, rows: Sequence[Mapping[str, Any]], where: object = "<rows>") -> pa.Table:
        """Build a validated table from row dicts (extra keys are an error)."""
        extra = sorted({k for r in rows for k in r} - set(self.names))
        if extra:
            raise SchemaError(where, f"{self.name}: unknown columns {extra}", "fix the writer")
        cols = {c.name: [r.get(c.name) for r in rows] for c in self.columns}
        return self.from_columns(cols, where)

    def from_columns(self, cols: Mapping[str, Iterable[Any]], where: object = "<columns>") -> pa.Table:
        """Build a validated table from a mapping of column name to values or arrays."""
        problems: list[str] = []
        missing = [n for n in self.names if n not in cols]
        extra = sorted(set(cols) - set(self.names))
        if missing:
            problems.append(f"missing columns {missing}")
        if extra:
            problems.append(f"unknown columns {extra}")
        if problems:
            raise SchemaError(where, f"{self.name}: " + "; ".join(problems), "fix the writer")
        arrays = []
        for c in self.columns:
            values = cols[c.name]
            try:
                arr = values if isinstance(values, pa.Array | pa.ChunkedArray) else pa.array(values)
                arr = arr.cast(c.type) if arr.type != c.type else arr
            except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError) as err:
                problems.append(f"column {c.name!r} cannot be {c.type}: {err}")
                continue
            arrays.append(arr)
        if problems:
            raise SchemaError(where, f"{self.name}: " + "; ".join(problems), "fix the writer")
        table = pa.Table.from_arrays(arrays, schema=self.arrow_schema())
        return self.validate(table, where)

    def conform(self, table: pa.Table, where: object) -> pa.Table:
        """Select and cast ``table``'s columns to this schema, then validate.

        A nullable column the table lacks (a file of an older version, written before the column was added) reads
        as nulls; a missing required column is an error.
        """
        absent = {c.name for c in self.columns if c.nullable and c.name not in table.column_names}
        missing = [n for n in self.names if n not in table.column_names and n not in absent]
        if absent:
            for c in self.columns:
                if c.name in absent:
                    table = table.append_column(c.name, pa.nulls(table.num_rows, c.type))
        if missing:
            raise SchemaError(
                where,
                f"{self.name} table lacks columns {missing} (schema version {self.version})",
                "re-create it with this version of gonogo-data",
            )
        return self.from_columns({n: table.column(n) for n in self.names}, where)

    def validate(self, table: pa.Table, where: object) -> pa.Table:
        """Check types, nulls and allowed values; report every problem in one error."""
        problems: list[str] = []
        if table.column_names != self.names:
            problems.append(f"columns {table.column_names} != declared {self.names}")
            raise SchemaError(where, f"{self.name}: " + "; ".join(problems), "fix the writer")
        for c in self.columns:
            col = table.column(c.name)
            if col.type != c.type:
                problems.append(f"column {c.name!r} is {col.type}, declared {c.type}")
                continue
            if not c.nullable and col.null_count:
                problems.append(f"column {c.name!r} has {col.null_count} nulls but is not nullable")
            if c.allowed is not None and len(col):
                bad = pc.unique(pc.filter(col, pc.invert(pc.is_in(col, pa.array(c.allowed)))))
                bad_values = [v for v in bad.to_pylist() if v is not None]
                if bad_values:
                    problems.append(f"column {c.name!r} has values {bad_values[:5]} not in {list(c.allowed)}")
        if problems:
            raise SchemaError(where, f"{self.name}: " + "; ".join(problems), "fix the writer")
        return table
