"""The notebooks' cell sources, one module per notebook (``CELLS``), built into
``notebooks/*.ipynb`` with their outputs by ``scripts/make_notebooks.py``."""
