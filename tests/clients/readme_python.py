"""Prints the README's Python example (the block under "### Python: `twin4d`") with its run
folder set to the one given, for CI to run it as a user would. Usage: readme_python.py README RUN"""

import re
import sys

text = open(sys.argv[1], encoding="utf-8").read()
section = text[text.index("### Python: `twin4d`") :]
block = re.search(r"```python\n(.*?)```", section, re.S).group(1)
line = re.search(r'^run = "[^"]*"', block, re.M)
if line is None:
    sys.exit("the README's Python example has no `run = \"...\"` line")
print(block.replace(line.group(0), f"run = {sys.argv[2]!r}", 1), end="")
