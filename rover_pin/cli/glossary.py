"""``rover-pin glossary``: each quantity's canonical name, symbol, unit, sign and frame (:mod:`rover_pin.glossary`)."""

from __future__ import annotations

from ._common import _table


def _cmd_glossary(args) -> int:
    from ..glossary import GLOSSARY, as_json
    from ..io import dumps

    if args.json:
        print(dumps(as_json()))
        return 0
    print(_table(["name", "symbol", "unit", "sign", "frame"],
                 [[q.name, q.symbol or "-", f"[{q.unit}]", q.sign, q.frame or "-"] for q in GLOSSARY]))
    deprecated = [f"  {q.name}: {', '.join(q.deprecated)}" for q in GLOSSARY if q.deprecated]
    if deprecated:
        print("\nolder names of the same quantities (deprecated; contracts keep them):\n" + "\n".join(deprecated))
    return 0
