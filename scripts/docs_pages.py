"""mkdocs-gen-files' script (mkdocs.yml): writes the generated reference pages into the build.

The pages exist only in the build (gen-files keeps them in memory and a temporary folder),
never in the tree; what they say comes from :mod:`docs_reference`.
"""

import sys
from pathlib import Path

import mkdocs_gen_files

sys.path.insert(0, str(Path(__file__).resolve().parent))
import docs_reference

for page, make in docs_reference.PAGES.items():
    with mkdocs_gen_files.open(page, "w") as fh:
        fh.write(make())
