"""Counts said in words: "1 stop", "3 stops"."""


def count(n, noun: str, plural: str | None = None) -> str:
    """`n` and `noun`, in the plural (`plural`, default `noun` + "s") unless `n` is 1."""
    return f"{n} {noun if n == 1 else plural or noun + 's'}"
