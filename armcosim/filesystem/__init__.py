"""What armcosim does on disk: whole-or-nothing writes (``writes``), the process's scratch folder
(``scratch``), and unpacking an archive with its room checked (``unpacking``)."""
