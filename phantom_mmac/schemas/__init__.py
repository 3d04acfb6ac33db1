"""The files the commands read, declared as pydantic models: :mod:`~phantom_mmac.schemas.train`
(``train --config``), :mod:`~phantom_mmac.schemas.sweep` (``sweep --config``),
:mod:`~phantom_mmac.schemas.study` (``evaluate --study``); each module's
``file_json_schema()`` is what ``phantom-mmac schema KIND`` prints, and
:mod:`~phantom_mmac.schemas.errors` makes the one-line message of a bad file. Nothing is
imported here: the train layer reads its schemas without the study's (which imports evaluate).
"""
