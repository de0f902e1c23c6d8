"""The one Markdown table writer of the offline commands, and the writer of an experiment's tables."""
import pathlib

from panto_msgs_py.output_files import atomic_output


def markdown_table(rows, headers):
    """Lines of a Markdown table with padded columns."""
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(headers)]
    lines = ['| ' + ' | '.join(str(h).ljust(w) for h, w in zip(headers, widths)) + ' |',
             '|' + '|'.join('-' * (w + 2) for w in widths) + '|']
    lines += ['| ' + ' | '.join(str(c).ljust(w) for c, w in zip(row, widths)) + ' |' for row in rows]
    return lines


def mean_and_spread(mean, spread, digits):
    """A table cell "mean ± spread" (over seeds or 2-span windows), both to ``digits`` decimals."""
    return f'{mean:.{digits}f} ± {spread:.{digits}f}'


def write_experiment_tables(out_dir, files):
    """An experiment's own tables ``{name: text}``, replaced on a rerun, atomically (never half-written)."""
    for name, text in files.items():
        with atomic_output(pathlib.Path(out_dir) / name, overwrite=True, what='experiment output') as temporary:
            temporary.write_text(text + '\n')
