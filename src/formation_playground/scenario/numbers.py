"""The base of every input model (scenario, expect, sweep grid, Monte Carlo): a JSON ``true``
or ``false`` is not a number.

Pydantic's lax mode takes ``true`` as 1 for a float or an int field, so ``"rate": true`` would
broadcast at 1 Hz and ``"uavs": [true]`` would mean UAV index 1. Strict mode would refuse it,
but also the text the CLI's comma-separated flags arrive as (``--alpha-beta 1,3``) and the JSON
lists given for tuples; so :class:`NumberFields` refuses a boolean anywhere in the value of a
field that takes numbers (in its lists and tuples too; a nested model checks its own fields),
before pydantic converts it, and keeps the rest of lax mode. The error has the exact location,
``uavs.0.shape.1``, as pydantic's own. (A validator on each field rather than number types
with a validator: those would move the bounds of ``Field(ge=...)`` out of the JSON schema.)
"""

from __future__ import annotations

import types
import typing
from typing import Annotated, Any, ClassVar, Literal, get_args, get_origin

from pydantic import BaseModel, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError


def _kinds(annotation: Any) -> set[type]:
    """The scalar types a field's annotation takes anywhere (in its lists, tuples and unions);
    a nested model is not looked into (it checks its own fields)."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _kinds(get_args(annotation)[0])
    if origin is Literal:
        return {type(value) for value in get_args(annotation)}
    if origin in (typing.Union, types.UnionType, list, tuple, set, frozenset):
        return set().union(*(_kinds(arg) for arg in get_args(annotation) if arg is not Ellipsis))
    if isinstance(annotation, type) and not issubclass(annotation, BaseModel):
        return {annotation}
    return set()


def _number_fields(model: type[BaseModel]) -> frozenset[str]:
    """The fields of ``model`` that take numbers (int or float) and never a boolean."""
    out = set()
    for name, field in model.model_fields.items():
        kinds = _kinds(field.annotation)
        if kinds & {int, float} and bool not in kinds:
            out.add(name)
    return frozenset(out)


def _boolean_at(value: object, path: tuple[int, ...] = ()) -> tuple[int, ...] | None:
    """Where the first boolean is in ``value`` (its lists and tuples), or None."""
    if isinstance(value, bool):
        return path
    if isinstance(value, list | tuple):
        for k, item in enumerate(value):
            found = _boolean_at(item, (*path, k))
            if found is not None:
                return found
    return None


class NumberFields(BaseModel):
    """A model whose number fields refuse ``true`` and ``false`` (module docstring). A check of
    the raw data before the fields are validated (a field validator on every field would also
    land on the discriminators, ``kind``, which pydantic forbids)."""

    #: The fields that take numbers only, found once per class when it is made.
    number_fields: ClassVar[frozenset[str]] = frozenset()

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        cls.number_fields = _number_fields(cls)

    @model_validator(mode="before")
    @classmethod
    def _no_booleans(cls, data: object) -> object:
        if not isinstance(data, dict):
            return data
        errors, numbers = [], cls.number_fields
        for name, value in data.items():
            if name not in numbers:
                continue
            where = _boolean_at(value)
            if where is not None:
                flag = "true" if _item(value, where) else "false"
                error = PydanticCustomError(
                    "bool_not_number",
                    "Input should be a number, not the boolean {flag}",
                    {"flag": flag},
                )
                errors.append(
                    InitErrorDetails(type=error, loc=(name, *where), input=_item(value, where))
                )
        if errors:
            raise ValidationError.from_exception_data(cls.__name__, errors)
        return data


def _item(value: Any, path: tuple[int, ...]) -> Any:
    for k in path:
        value = value[k]
    return value
