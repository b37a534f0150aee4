# Tower region 1 (geometry in towerbench.tower)
id: 1
name: region1
