"""How avoid's result records are shown: one console renderer (console.py, rich tables for the
commands) and one markdown renderer (markdown.py, for the files a run writes and the pages made
from them) per record of formats/: the eval summary, the suite report, crash forensics and the
pipeline report. Every command and page that shows a record calls these; none formats its own."""
