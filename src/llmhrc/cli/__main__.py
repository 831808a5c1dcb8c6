"""``python -m llmhrc.cli``: the same as the installed ``llmhrc`` script."""

from llmhrc.cli.main import main

main()
