"""Print the N-th fenced code block of README.md (1-based): the commands CI runs."""

import re
import sys
from pathlib import Path

text = Path(__file__).resolve().parents[1].joinpath("README.md").read_text()
blocks = re.findall(r"^```[a-z]*\n(.*?)^```", text, flags=re.S | re.M)
print(blocks[int(sys.argv[1]) - 1].strip())
