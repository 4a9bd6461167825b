from pipeline.report.study import main

main()
