"""The upload inspection refuses the hostile corpus as the readers do: one line, the user's
file name, never a server path nor a server error (uploads are untrusted input)."""

from __future__ import annotations

import pytest

from helpers.hostile_files import BAG_FORMATS, MAP_FORMATS, hostile_files
from paloc_server.services.inspect_upload import RejectedError, inspect_file


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return [
        c
        for c in hostile_files(tmp_path_factory.mktemp("hostile_uploads"))
        if c.format in (*MAP_FORMATS, *BAG_FORMATS)
    ]


@pytest.mark.parametrize("kind", ["map", "sequence"])
def test_uploads_of_the_hostile_corpus_are_rejected(corpus, kind):
    formats = MAP_FORMATS if kind == "map" else BAG_FORMATS
    cases = [c for c in corpus if c.format in formats]
    assert len(cases) > 50
    problems = []
    for case in cases:
        filename = f"my {case.kind}{case.path.suffix}"
        try:
            inspect_file(kind, case.path, filename)
        except RejectedError as error:
            reason = error.reason
            if "\n" in reason or not reason.startswith(f"{filename}: "):
                problems.append(f"{case.id}: {reason!r}")
            elif str(case.path.parent) in reason or "unreadable" in reason:
                problems.append(f"{case.id}: a server path or a reader crash: {reason}")
        else:
            problems.append(f"{case.id}: accepted")
    assert not problems, "\n".join(problems)
