"""The examples in hauv's docstrings run as tests (sybil's doctest parser); the documents'
code blocks run from docs/conftest.py."""

from doctest import ELLIPSIS, NORMALIZE_WHITESPACE

from sybil import Sybil
from sybil.parsers.rest import DocTestParser

pytest_collect_file = Sybil(parsers=[DocTestParser(optionflags=ELLIPSIS | NORMALIZE_WHITESPACE)],
                            patterns=["*.py"], path="python/hauv", name="docstrings").pytest()
