"""
Clear the outputs of the notebooks in this folder (run before committing them).

    python notebooks/strip_outputs.py            # every *.ipynb here
    python notebooks/strip_outputs.py A.ipynb    # just these

tests/test_notebooks.py fails while a committed notebook holds outputs.
"""

import pathlib
import sys

import nbformat


def strip(path) -> bool:
    """Clear outputs and execution counts of one notebook; True if it changed."""
    nb = nbformat.read(path, as_version=4)
    changed = False
    for cell in nb.cells:
        if cell.cell_type != 'code':
            continue
        if cell.get('outputs') or cell.get('execution_count') is not None:
            changed = True
        cell['outputs'] = []
        cell['execution_count'] = None
        for key in ('execution', 'collapsed', 'scrolled'):
            if key in cell.metadata:
                del cell.metadata[key]
                changed = True
    if changed:
        nbformat.write(nb, path)
    return changed


if __name__ == '__main__':
    here = pathlib.Path(__file__).resolve().parent
    paths = [pathlib.Path(p) for p in sys.argv[1:]] or sorted(here.glob('*.ipynb'))
    for p in paths:
        print(f'{p}: {"stripped" if strip(p) else "clean"}')
