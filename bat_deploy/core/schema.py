"""Declarative schemas for the files users write: the single source of validation, its error messages and
the published JSON Schemas (``docs/schemas/``) that editors use to complete and check the files.

A :class:`Schema` lists the keys a mapping may hold, each a :class:`Field` with its type, bounds, default
and one line of documentation. :meth:`Schema.validate` checks a parsed YAML document against it and raises
:class:`~bat_deploy.core.errors.ConfigError` naming the file, the dotted field and the expected value; an
unknown key is an error that lists the allowed keys and suggests the nearest ("did you mean ...").
:meth:`Schema.json_schema` writes the same rules as JSON Schema (draft 2020-12). Semantic checks that need
more than one field (a frame range inside a clip, a push on a body of the model) stay with the loaders.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Any

from bat_deploy.core.errors import ConfigError

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
_TYPES = {"number": (int, float), "integer": (int,), "string": (str,), "boolean": (bool,), "array": (list,),
          "object": (dict,)}


@dataclass(frozen=True)
class Field:
    """One key of a mapping.

    Attributes:
        type: ``number``, ``integer``, ``string``, ``boolean``, ``array``, ``object`` or ``any``.
        doc: What the key means, with its unit.
        required: The key must be present. default: Value when absent (documentation and JSON Schema).
        minimum, maximum: Inclusive bounds of a number. enum: The allowed values.
        items: Schema of each array item (a Field, or a Schema for mappings).
        min_items, max_items: Array length bounds.
        schema: Schema of a nested mapping.
        nullable: ``null`` is allowed too.
    """

    type: str
    doc: str
    required: bool = False
    default: Any = None
    minimum: float | None = None
    maximum: float | None = None
    enum: tuple[Any, ...] | None = None
    items: Field | Schema | None = None
    min_items: int | None = None
    max_items: int | None = None
    schema: Schema | None = None
    nullable: bool = False

    def expected(self) -> str:
        """The expected value in words (for error messages)."""
        if self.enum is not None:
            return "one of " + ", ".join(repr(v) for v in self.enum)
        what = {"number": "a number", "integer": "an integer", "string": "a string", "boolean": "true or false",
                "array": "a list", "object": "a mapping", "any": "a value"}[self.type]
        if self.minimum is not None and self.maximum is not None:
            what += f" in [{self.minimum:g}, {self.maximum:g}]"
        elif self.minimum is not None:
            what += f" >= {self.minimum:g}"
        elif self.maximum is not None:
            what += f" <= {self.maximum:g}"
        lo, hi = self.min_items, self.max_items
        if self.type == "array" and lo is not None and lo == hi:
            what = f"a list of {lo}"
        elif self.type == "array" and lo is not None and hi is not None:
            what = f"a list of {lo} to {hi} items"
        elif self.type == "array" and lo:
            what = f"a list of at least {lo}"
        elif self.type == "array" and hi is not None:
            what = f"a list of at most {hi}"
        return what + (" or null" if self.nullable else "")

    def check(self, value: Any, src: str, where: str) -> None:
        """Raise ConfigError when ``value`` does not fit."""
        if value is None and self.nullable:
            return
        if self.type != "any":
            ok = isinstance(value, _TYPES[self.type]) and not (self.type in ("number", "integer")
                                                               and isinstance(value, bool))
            if not ok:
                raise ConfigError(src, where, f"is {value!r}; expected {self.expected()}")
        if self.enum is not None and value not in self.enum:
            raise ConfigError(src, where, f"is {value!r}; expected {self.expected()}")
        if self.type in ("number", "integer") and ((self.minimum is not None and value < self.minimum)
                                                   or (self.maximum is not None and value > self.maximum)):
            raise ConfigError(src, where, f"is {value!r}; expected {self.expected()}")
        if self.type == "array":
            if (self.min_items is not None and len(value) < self.min_items) or (
                    self.max_items is not None and len(value) > self.max_items):
                raise ConfigError(src, where, f"has {len(value)} items; expected {self.expected()}")
            if self.items is not None:
                for i, item in enumerate(value):
                    _check_item(self.items, item, src, f"{where}[{i}]")
        if self.type == "object" and self.schema is not None:
            self.schema.validate(value, src, where)

    def json(self) -> dict[str, Any]:
        """This field as a JSON Schema."""
        out: dict[str, Any] = {"description": self.doc}
        if self.type != "any":
            out["type"] = [self.type, "null"] if self.nullable else self.type
        for key, val in (("minimum", self.minimum), ("maximum", self.maximum), ("minItems", self.min_items),
                         ("maxItems", self.max_items)):
            if val is not None:
                out[key] = val
        if self.enum is not None:
            out["enum"] = list(self.enum)
        if self.default is not None:
            out["default"] = self.default
        if self.items is not None:
            out["items"] = self.items.json_schema(top=False) if isinstance(self.items, Schema) else self.items.json()
        if self.schema is not None:
            out.update(self.schema.json_schema(top=False))
            out["description"] = self.doc
            if self.nullable:
                out["type"] = ["object", "null"]
        return out


def _check_item(item: Field | Schema, value: Any, src: str, where: str) -> None:
    if isinstance(item, Schema):
        item.validate(value, src, where)
    else:
        item.check(value, src, where)


@dataclass(frozen=True)
class Schema:
    """The keys a mapping may hold.

    Attributes:
        title: What the mapping is (``task``, ``task segment``, ...).
        fields: Allowed keys in documentation order.
        open: Unknown keys are allowed (a mapping whose keys are the user's, e.g. term params).
        variant_key: For a tagged mapping, the key that selects the variant (e.g. a segment's ``kind``).
        variants: Variant value -> the schema of that variant (its fields include ``variant_key``).
    """

    title: str
    fields: dict[str, Field] = field(default_factory=dict)
    open: bool = False
    variant_key: str | None = None
    variants: dict[str, Schema] = field(default_factory=dict)

    def validate(self, doc: Any, src: str, where: str = "") -> dict[str, Any]:
        """Check ``doc`` (the mapping at ``where`` in file ``src``); returns it. Raises ConfigError."""
        if not isinstance(doc, dict):
            raise ConfigError(src, where, f"is {type(doc).__name__} {doc!r:.60}; expected a mapping ({self.title})")
        if self.variant_key is not None:
            tag = doc.get(self.variant_key)
            if tag not in self.variants:
                raise ConfigError(src, _join(where, self.variant_key),
                                  f"is {tag!r}; expected one of {', '.join(self.variants)}")
            return self.variants[tag].validate(doc, src, where)
        if not self.open:
            for key in doc:
                if key not in self.fields:
                    raise ConfigError(src, _join(where, str(key)), self.unknown_key_problem(str(key)))
        for name, f in self.fields.items():
            if name not in doc:
                if f.required:
                    raise ConfigError(src, _join(where, name), f"is missing; expected {f.expected()} ({f.doc})")
                continue
            f.check(doc[name], src, _join(where, name))
        return doc

    def unknown_key_problem(self, key: str) -> str:
        """The message for an unknown key: what is allowed here, and the nearest allowed key."""
        allowed = list(self.fields)
        near = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        return f"is not a key of a {self.title}{hint} (allowed: {', '.join(allowed)})"

    def json_schema(self, top: bool = True, schema_id: str | None = None) -> dict[str, Any]:
        """The same rules as a JSON Schema document (``top``) or sub-schema."""
        out: dict[str, Any] = {}
        if top:
            out["$schema"] = JSON_SCHEMA_DIALECT
            if schema_id:
                out["$id"] = schema_id
        out["title"] = self.title
        if self.variant_key is not None:
            out["type"] = "object"
            out["required"] = [self.variant_key]
            out["oneOf"] = [v.json_schema(top=False) for v in self.variants.values()]
            return out
        out["type"] = "object"
        out["properties"] = {k: f.json() for k, f in self.fields.items()}
        req = [k for k, f in self.fields.items() if f.required]
        if req:
            out["required"] = req
        out["additionalProperties"] = self.open
        return out


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


__all__ = ["Field", "Schema"]
