"""The ``tugwar`` command: subcommands in their own modules, errors reported in one line."""
