"""What a user sees while armcosim works: progress lines and bars (``progress``) and figures made
without pyplot, in a helper process where one helps (``plotting``)."""
