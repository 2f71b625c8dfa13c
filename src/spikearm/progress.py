"""Progress bars (tqdm) for long work: shown when asked and the output is a terminal, never
written into a file or a pipe as escape codes and blank lines."""

from tqdm import tqdm


def bar(iterable=None, show: bool = True, **options) -> tqdm:
    """A tqdm bar over `iterable` (or of `total=`), drawn if `show` and stderr is a terminal."""
    return tqdm(iterable, disable=None if show else True, **options)


write = tqdm.write
"""Print a line without breaking the bars drawn."""
